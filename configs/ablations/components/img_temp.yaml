# Ablation row "Img+Temp" (paper Tab. 3/4): image-level outputs of all frames warped and aggregated (masked max); no BEV decoder
# An overlay: widths come from the model config before it (configs/model/*.yaml); only the toggles are set here.
model:
  init_args:
    image_branch:
      class_path: bevlab.models.StaticObjectImageBranch
    aggregator:
      class_path: bevlab.models.MaskedMax
    bev_decoder: null
    post_mean: false
