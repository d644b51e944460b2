# Ablation row "Img" (paper Tab. 3/4: the DeepLab baseline): the image-level branch alone, trained on image-level
# labels only (no BEV-space loss reaches it); at evaluation its reference-frame output is warped to the BEV with
# the ground-truth projection. No BEV decoder, no temporal aggregation.
# The image-level occlusion head is this row's only occlusion estimate: it gets the weight of the static image
# term (2.0) instead of the authors' 0.002, which gives it almost no signal at small budgets (docs/ablation.md).
# An overlay: widths come from the model config before it (configs/model/*.yaml); only the toggles are set here.
model:
  init_args:
    image_branch:
      class_path: bevlab.models.StaticObjectImageBranch
    aggregator:
      class_path: bevlab.models.ReferenceOnly
    bev_decoder: null
    post_mean: false
    supervise_warped_image: false
    loss_weights:
      image_occlusion: 2.0
