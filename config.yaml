# lightning.pytorch==2.6.6
seed_everything: 0
trainer:
  accelerator: auto
  strategy: auto
  devices: auto
  num_nodes: 1
  precision: null
  logger: false
  callbacks:
  - class_path: lightning.pytorch.callbacks.ModelCheckpoint
    init_args:
      dirpath: null
      filename: epoch{epoch:03d}-miou{val/iou_mean:.4f}
      monitor: val/iou_mean
      verbose: false
      save_last: true
      save_top_k: 1
      save_on_exception: false
      save_weights_only: false
      mode: max
      auto_insert_metric_name: false
      every_n_train_steps: null
      train_time_interval: null
      every_n_epochs: null
      save_on_train_epoch_end: null
      enable_version_counter: true
  fast_dev_run: false
  max_epochs: 1
  min_epochs: null
  max_steps: -1
  min_steps: null
  max_time: 00:00:08:30
  limit_train_batches: null
  limit_val_batches: null
  limit_test_batches: null
  limit_predict_batches: null
  overfit_batches: 0.0
  val_check_interval: null
  check_val_every_n_epoch: 1
  num_sanity_val_steps: 0
  log_every_n_steps: 20
  enable_checkpointing: null
  enable_progress_bar: null
  enable_model_summary: null
  accumulate_grad_batches: 1
  gradient_clip_val: null
  gradient_clip_algorithm: null
  deterministic: null
  benchmark: null
  inference_mode: true
  use_distributed_sampler: true
  profiler: null
  detect_anomaly: false
  barebones: false
  plugins: null
  sync_batchnorm: false
  reload_dataloaders_every_n_epochs: 0
  default_root_dir: null
  enable_autolog_hparams: true
  model_registry: null
model:
  class_path: bevlab.tasks.BEVSegmentationTask
  init_args:
    backbone:
      class_path: bevlab.models.ResNetBackbone
      init_args:
        name: resnet18
        stages: 2
        out_channels: 64
        skip_channels: null
        weights: None
        frozen_stages: 0
        freeze_bn: false
    image_branch:
      class_path: bevlab.models.StaticObjectImageBranch
      init_args:
        channels: 32
        object_channels: null
    aggregator:
      class_path: bevlab.models.MaskedMax
    bev_decoder:
      class_path: bevlab.models.ResidualBEVDecoder
      init_args:
        channels: 64
        blocks: 2
        up_channels: 32
        coord_conv: true
        coord_scale: 25.0
    post_mean: false
    margins:
    - 12.0
    - 12.0
    - 12.0
    alpha_power: 0.5
    focal_gamma: 2.0
    occluded_weight: 0.1
    loss_weights:
      bev: 1.0
      image_static: 2.0
      image_objects: 20.0
      image_occlusion: 0.002
    thresholds: 0.5
    eval_pose_noise_std: 0.0
    optimizer:
      class_path: torch.optim.Adam
      init_args:
        lr: 0.001
        betas:
        - 0.9
        - 0.999
        eps: 1.0e-08
        weight_decay: 0.0001
        amsgrad: false
        foreach: null
        maximize: false
        capturable: false
        differentiable: false
        fused: null
        decoupled_weight_decay: false
    lr_scheduler: null
    monitor: val/iou_mean
    val_images: 4
data:
  class_path: bevlab.data.argoverse2.Argoverse2DataModule
  init_args:
    root: data/synthetic-av2
    labels: null
    train_logs: null
    val_logs: null
    camera: ring_front_center
    image_size:
    - 128
    - 96
    train_num_frames: 3
    train_ref_index: 1
    train_gap:
    - 1
    - 2
    eval_num_frames: 3
    eval_ref_index: 1
    eval_gap:
    - 2
    - 2
    image_label_stride: 4
    classes: static
    batch_size: 4
    num_workers: 0
    pin_memory: false
    augment: true
    jitter:
    - 0.3
    - 0.3
    - 0.3
    - 0.05
optimizer: null
lr_scheduler: null
ckpt_path: null
weights_only: null
