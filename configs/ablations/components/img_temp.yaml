# Ablation row "Img+Temp" (paper Tab. 3/4): the Img row's network (image-level labels only, no BEV-space loss),
# its warped per-frame outputs aggregated over the frames of the clip (masked max). No BEV decoder.
# Image-level occlusion weight 2.0 as in the Img row (components/img.yaml).
# An overlay: widths come from the model config before it (configs/model/*.yaml); only the toggles are set here.
model:
  init_args:
    image_branch:
      class_path: bevlab.models.StaticObjectImageBranch
    aggregator:
      class_path: bevlab.models.MaskedMax
    bev_decoder: null
    post_mean: false
    supervise_warped_image: false
    loss_weights:
      image_occlusion: 2.0
