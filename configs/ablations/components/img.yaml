# Ablation row "Img" (paper Tab. 3/4): image-level branch only, warped to BEV; no BEV decoder, reference frame only (DeepLab baseline)
# An overlay: widths come from the model config before it (configs/model/*.yaml); only the toggles are set here.
model:
  init_args:
    image_branch:
      class_path: bevlab.models.StaticObjectImageBranch
    aggregator:
      class_path: bevlab.models.ReferenceOnly
    bev_decoder: null
    post_mean: false
