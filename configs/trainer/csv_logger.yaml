# CSV logging instead of TensorBoard: an overlay of any complete config, e.g.
#   bevlab fit --config configs/quickstart.yaml --config configs/trainer/csv_logger.yaml
# Lightning's CSVLogger keeps the save_dir and name of the config before it (runs/quickstart/version_N/):
# metrics.csv (one row per logged step, columns as the TensorBoard tags: train/loss, val/iou/<class>, ...),
# hparams.yaml, config.yaml and checkpoints/; the validation pictures go to val_images/ there as PNG files.
trainer:
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
