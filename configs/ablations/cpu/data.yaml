# CPU-sized data of the ablation grids (*_cpu.yaml): the synthetic world's `benchmark` preset, 48 scenes of 40
# keyframes (about 10 of them validation) with 225 x 400 camera images, made by the grids' setup commands (the
# relative paths are in the data home, $BEVLAB_DATA, for these commands and the dataroot alike; docs/data.md):
#   bevlab synth --out synthetic-benchmark-cpu --preset benchmark --scenes 48 --image-size 225 400
#   bevlab prepare nuscenes --dataroot synthetic-benchmark-cpu --version v1.0-synth \
#       --out synthetic-benchmark-cpu-labels/v1.0-synth
# Images resized to 96 x 176. Frames: N = 3 for training (one past, one future, gap 1-3 keyframes; the paper
# trains with N = 4, one past and two future), the paper's N = 5 for evaluation (one past, three future, gap 3).
data:
  class_path: bevlab.data.nuscenes.NuScenesDataModule
  init_args:
    dataroot: synthetic-benchmark-cpu
    version: v1.0-synth
    split: synthetic
    image_size: [96, 176]
    train_num_frames: 3
    train_ref_index: 1
    train_gap: [1, 3]
    eval_num_frames: 5
    eval_ref_index: 1
    eval_gap: [3, 3]
    classes: static
    batch_size: 4
    num_workers: 0
