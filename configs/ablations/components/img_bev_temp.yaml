# Ablation row "Img+BEV+Temp" (paper Tab. 3/4): the full method: image branch, masked-max temporal aggregation, BEV decoder
# An overlay: widths come from the model config before it (configs/model/*.yaml); only the toggles are set here.
model:
  init_args:
    image_branch:
      class_path: bevlab.models.StaticObjectImageBranch
    aggregator:
      class_path: bevlab.models.MaskedMax
    bev_decoder:
      class_path: bevlab.models.ResidualBEVDecoder
    post_mean: false
    supervise_warped_image: false
