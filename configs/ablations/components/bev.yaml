# Ablation row "BEV" (paper Tab. 3/4): BEV decoder on the warped backbone features of the reference frame; no image branch
# An overlay: widths come from the model config before it (configs/model/*.yaml); only the toggles are set here.
model:
  init_args:
    image_branch: null
    aggregator:
      class_path: bevlab.models.ReferenceOnly
    bev_decoder:
      class_path: bevlab.models.ResidualBEVDecoder
    post_mean: false
    supervise_warped_image: false
