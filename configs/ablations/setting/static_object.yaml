# Class setting "static_object" (paper Tab. 2/4): PON's 14 classes (4 static + 10 objects); the 14-class mean.
# An overlay of the data module's classes (NuScenesDataModule and data modules with the same option).
data:
  init_args:
    classes: static_object
