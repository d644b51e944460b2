# The base of every bevlab run: the task, the optimiser and the trainer. Compose it with a data config, a model
# config and ablation overlays (later files win):
#   bevlab fit --config configs/base.yaml --config configs/data/<data>.yaml --config configs/model/light.yaml \
#              --config configs/ablations/components/bev_temp.yaml
seed_everything: 0
trainer:
  max_epochs: 20
  log_every_n_steps: 10
  logger:
    class_path: lightning.pytorch.loggers.TensorBoardLogger
    init_args:
      save_dir: runs
      name: bevlab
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
model:
  class_path: bevlab.tasks.BEVSegmentationTask
  init_args:
    optimizer:
      class_path: torch.optim.Adam
      init_args:
        lr: 1.0e-4
        weight_decay: 1.0e-4  # the authors' value
