# Class setting "static" (paper Tab. 1/3): 6 static classes + occlusion; means 4-Mean and 7-Mean.
# An overlay of the data module's classes (NuScenesDataModule and data modules with the same option).
data:
  init_args:
    classes: static
