# Ablation row "Post" (paper Tab. 3/4): the single-frame Img+BEV network run on every frame at evaluation, BEV outputs warped to the reference and averaged where seen
# An overlay: widths come from the model config before it (configs/model/*.yaml); only the toggles are set here.
model:
  init_args:
    image_branch:
      class_path: bevlab.models.StaticObjectImageBranch
    aggregator:
      class_path: bevlab.models.ReferenceOnly
    bev_decoder:
      class_path: bevlab.models.ResidualBEVDecoder
    post_mean: true
    supervise_warped_image: false
