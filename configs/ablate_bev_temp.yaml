# The user's example: BEV decoder + temporal aggregation, no image branch (the paper's "BEV+Temp" row) at the
# quickstart's light CPU size and data, as one complete config:
#   bevlab fit --config configs/ablate_bev_temp.yaml
# The same row on another setup is the overlay configs/ablations/components/bev_temp.yaml, e.g.
#   bevlab fit --config configs/paper_static.yaml --config configs/ablations/components/bev_temp.yaml
seed_everything: 0
trainer:
  max_epochs: 8
  max_time: "00:00:09:00"
  num_sanity_val_steps: 0
  log_every_n_steps: 10
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        monitor: val/iou_mean
        mode: max
        save_last: true
        filename: "epoch{epoch:03d}-miou{val/iou_mean:.4f}"
        auto_insert_metric_name: false
    # bevlab's reporting (bevlab.callbacks): the IoU table after every validation/test, drawings of the first
    # validation samples (to TensorBoard, W&B or MLflow, else PNGs in the run folder), the count of skipped
    # bad samples, and a notice when training stops before its planned steps (e.g. max_time)
    - class_path: bevlab.callbacks.IoUTable
    - class_path: bevlab.callbacks.ValidationPictures
      init_args:
        count: 4
    - class_path: bevlab.callbacks.SkippedSamples
    - class_path: bevlab.callbacks.StoppedEarlyNotice
data:
  class_path: bevlab.data.nuscenes.NuScenesDataModule
  init_args:
    dataroot: synthetic           # the built-in synthetic world, in the data home (made on first use)
    version: v1.0-synth
    image_size: [96, 176]
    train_num_frames: 3
    train_ref_index: 1
    train_gap: [1, 2]
    eval_num_frames: 3
    eval_ref_index: 1
    eval_gap: [2, 2]
    classes: static               # 6 static classes + occlusion
    batch_size: 4
    num_workers: 0
model:
  class_path: bevlab.tasks.BEVSegmentationTask
  init_args:
    backbone:
      class_path: bevlab.models.ResNetBackbone
      init_args:
        name: resnet18
        stages: 2
        out_channels: 64
    image_branch: null            # no image-level branch
    aggregator:                   # temporal aggregation over every frame of the clip
      class_path: bevlab.models.MaskedMax
    bev_decoder:
      class_path: bevlab.models.ResidualBEVDecoder
      init_args:
        channels: 64
        blocks: 2
        up_channels: 32
    optimizer:
      class_path: torch.optim.Adam
      init_args:
        lr: 1.0e-3
        weight_decay: 1.0e-4
