# The built-in synthetic world in Argoverse 2 format (6 train + 2 val logs, portrait ring_front_center),
# generated with its labels into synthetic-av2 (+ synthetic-av2-labels) of the data home on first use, about
# 30 s. A data overlay:
#   bevlab fit --config configs/quickstart.yaml --config configs/data/argoverse2_synthetic.yaml
# The model's heads size themselves from the data module (drivable_area, ped_crossing, lane + occlusion here).
# Every init_arg is stated: a later config that swaps class_path keeps the earlier one's init_args this class
# also accepts (e.g. the quickstart's nuScenes image_size).
data:
  class_path: bevlab.data.argoverse2.Argoverse2DataModule
  init_args:
    root: synthetic-av2           # the built-in synthetic world, in the data home (made on first use)
    labels: null                  # <root>-labels/{train,val}
    train_logs: null
    val_logs: null
    camera: ring_front_center
    image_size: [128, 96]         # portrait, like the 2048 x 1550 camera
    train_num_frames: 3
    train_ref_index: 1
    train_gap: [1, 2]             # labelled frames are 0.5 s apart (every 5th 10 Hz sweep)
    eval_num_frames: 3
    eval_ref_index: 1
    eval_gap: [2, 2]
    image_label_stride: 4
    classes: static               # drivable_area, ped_crossing, lane + occlusion; static_object: PON's 8
    batch_size: 4
    num_workers: 0
    pin_memory: false
    augment: true
