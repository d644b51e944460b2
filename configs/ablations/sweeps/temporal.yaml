# The paper's Fig. "ablation": one trained model evaluated with 1-5 frames, several frame gaps and pose noise.
# Every point states all the evaluation options it depends on (a point equal to a run's own evaluation settings
# reuses its main test). N >= 2 has one past frame, the others in the future (the paper's N = 5 layout).
- name: frames
  label: number of frames N (gap 3)
  points:
    1: {data: {init_args: {eval_num_frames: 1, eval_ref_index: 0, eval_gap: [3, 3]}}}
    2: {data: {init_args: {eval_num_frames: 2, eval_ref_index: 1, eval_gap: [3, 3]}}}
    3: {data: {init_args: {eval_num_frames: 3, eval_ref_index: 1, eval_gap: [3, 3]}}}
    4: {data: {init_args: {eval_num_frames: 4, eval_ref_index: 1, eval_gap: [3, 3]}}}
    5: {data: {init_args: {eval_num_frames: 5, eval_ref_index: 1, eval_gap: [3, 3]}}}
- name: gap
  label: frame gap [keyframes] (N = 5)
  points:
    1: {data: {init_args: {eval_num_frames: 5, eval_ref_index: 1, eval_gap: [1, 1]}}}
    2: {data: {init_args: {eval_num_frames: 5, eval_ref_index: 1, eval_gap: [2, 2]}}}
    3: {data: {init_args: {eval_num_frames: 5, eval_ref_index: 1, eval_gap: [3, 3]}}}
    4: {data: {init_args: {eval_num_frames: 5, eval_ref_index: 1, eval_gap: [4, 4]}}}
- name: noise
  label: pose-noise std [m] (N = 5, gap 3)
  points:
    0.0: {data: {init_args: {eval_num_frames: 5, eval_ref_index: 1, eval_gap: [3, 3]}}, model: {init_args: {eval_pose_noise_std: 0.0}}}
    0.1: {data: {init_args: {eval_num_frames: 5, eval_ref_index: 1, eval_gap: [3, 3]}}, model: {init_args: {eval_pose_noise_std: 0.1}}}
    0.2: {data: {init_args: {eval_num_frames: 5, eval_ref_index: 1, eval_gap: [3, 3]}}, model: {init_args: {eval_pose_noise_std: 0.2}}}
    0.5: {data: {init_args: {eval_num_frames: 5, eval_ref_index: 1, eval_gap: [3, 3]}}, model: {init_args: {eval_pose_noise_std: 0.5}}}
    1.0: {data: {init_args: {eval_num_frames: 5, eval_ref_index: 1, eval_gap: [3, 3]}}, model: {init_args: {eval_pose_noise_std: 1.0}}}
