# Ablation row "Img (BEV-supervised)": NOT the paper's Img row. The Img row's network (image branch, no BEV
# decoder, reference frame only), but its warped image-level logits are also supervised by the BEV focal loss at
# 0.25 m, so the image branch gets BEV-space gradients: a stronger baseline than the paper's DeepLab row (and
# bevlab 0.1's "Img"). Image-level occlusion weight 2.0 as in the Img row, so the two rows differ only by the
# BEV-space loss.
# An overlay: widths come from the model config before it (configs/model/*.yaml); only the toggles are set here.
model:
  init_args:
    image_branch:
      class_path: bevlab.models.StaticObjectImageBranch
    aggregator:
      class_path: bevlab.models.ReferenceOnly
    bev_decoder: null
    post_mean: false
    supervise_warped_image: true
    loss_weights:
      image_occlusion: 2.0
