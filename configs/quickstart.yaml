# Quickstart: the full method (image branch + temporal aggregation + BEV decoder) at a light CPU size, trained on
# the built-in synthetic world (generated with its labels into `synthetic` of the data home on first use:
# $BEVLAB_DATA, default ~/.cache/bevlab; docs/data.md).
#   bevlab fit --config configs/quickstart.yaml
# Trains in about 10 minutes on 2 CPU cores (first use included) and prints the per-class IoU table (visible and
# FOV settings) after every validation. Metrics and drawings of validation samples go to runs/quickstart/
# (TensorBoard: `tensorboard --logdir runs`; --config configs/trainer/csv_logger.yaml for CSV files instead).
seed_everything: 0
trainer:
  max_epochs: 6
  max_time: "00:00:12:00"   # a guard for slow or busy machines (training only; first use also makes the data, ~2 min)
  log_every_n_steps: 20
  num_sanity_val_steps: 0
  logger:
    class_path: lightning.pytorch.loggers.TensorBoardLogger
    init_args:
      save_dir: runs
      name: quickstart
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
    image_branch:
      class_path: bevlab.models.StaticObjectImageBranch
      init_args:
        channels: 32
    aggregator:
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
    lr_scheduler:                 # cosine from 1e-3 to 0 over the planned steps (max_epochs x batches), so
      class_path: bevlab.optim.CosineAnnealing   # that the last model is the one trained at the lowest rate
      init_args:
        final_fraction: 0.0
