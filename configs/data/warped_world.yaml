# A tiny learnable stand-in dataset (bevlab.testing): a random flat world warped into each camera. Instant and
# exact; for smoke tests and plugin CI, not for numbers.
data:
  class_path: bevlab.testing.WarpedWorldDataModule
  init_args:
    train_clips: 4
    val_clips: 2
    frames: 3
    ref_index: 1
    image_size: [48, 80]
    grid:
      x_min: -12.0
      x_max: 12.0
      z_min: 1.0
      z_max: 25.0
      resolution: 0.5
    static_classes: [drivable_area, ped_crossing, walkway, carpark]
    object_classes: []
    predict_occlusion: false
    batch_size: 2
