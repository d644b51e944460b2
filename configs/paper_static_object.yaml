# The paper's static+object setting (Tab. 2/4) on real nuScenes, for a GPU machine: DeepLabV3+ (ResNet-50, output
# stride 8) backbone, image branch, masked-max temporal aggregation, residual BEV decoder; 448 x 800 images;
# N = 4 training frames (one past, two future, gap 1-3 keyframes), N = 5 evaluation frames (one past, three
# future, gap 3); PON's scene split; PON's 14 classes (4 static + 10 objects, as in PON's label files).
#   bevlab prepare nuscenes --dataroot /data/nuscenes --version v1.0-trainval --out /data/nuscenes-labels/v1.0-trainval
#   bevlab fit --config configs/paper_static_object.yaml --data.init_args.dataroot /data/nuscenes
# Other rows of the ablation: add an overlay, e.g. --config configs/ablations/components/bev_temp.yaml
seed_everything: 0
trainer:
  accelerator: gpu
  devices: 1
  precision: bf16-mixed
  max_epochs: 30
  log_every_n_steps: 50
  logger:
    class_path: lightning.pytorch.loggers.TensorBoardLogger
    init_args:
      save_dir: runs
      name: paper_static_object
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        monitor: val/iou_mean
        mode: max
        save_last: true
        filename: "epoch{epoch:03d}-miou{val/iou_mean:.4f}"
        auto_insert_metric_name: false
    - class_path: lightning.pytorch.callbacks.LearningRateMonitor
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
    dataroot: nuscenes             # your nuScenes root: in the data home, or an absolute path (override it)
    version: v1.0-trainval
    split: pon
    image_size: [448, 800]
    train_num_frames: 4
    train_ref_index: 1
    train_gap: [1, 3]
    eval_num_frames: 5
    eval_ref_index: 1
    eval_gap: [3, 3]
    classes: static_object
    batch_size: 2
    num_workers: 8
    pin_memory: true
model:
  class_path: bevlab.tasks.BEVSegmentationTask
  init_args:
    backbone:
      class_path: bevlab.models.DeepLabV3PlusResNet50
      init_args:
        out_channels: 256
        skip_channels: 48
        atrous_rates: [12, 24, 36]
        # the paper starts from Cityscapes DeepLabV3+ (not in torchvision: pass a local file if you have one);
        # this torchvision name downloads once into $TORCH_HOME
        weights: DeepLabV3_ResNet50_Weights.COCO_WITH_VOC_LABELS_V1
        freeze_bn: true
    image_branch:
      class_path: bevlab.models.StaticObjectImageBranch
      init_args:
        channels: 128
    aggregator:
      class_path: bevlab.models.MaskedMax
    bev_decoder:
      class_path: bevlab.models.ResidualBEVDecoder
      init_args:
        channels: 256
        blocks: 3
        up_channels: 128
    margins: [12.0, 12.0, 12.0]
    occluded_weight: 0.1
    optimizer:
      class_path: torch.optim.Adam
      init_args:
        lr: 1.0e-4
        weight_decay: 1.0e-4   # the authors' value
    lr_scheduler:
      class_path: torch.optim.lr_scheduler.ReduceLROnPlateau
      init_args:
        mode: max
        factor: 0.5
        patience: 3
