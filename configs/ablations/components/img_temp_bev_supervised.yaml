# Ablation row "Img+Temp (BEV-supervised)": NOT the paper's Img+Temp row. Warped image-level outputs aggregated
# over the frames (masked max), no BEV decoder, and the aggregated BEV logits supervised by the BEV focal loss
# (see components/img_bev_supervised.yaml).
# An overlay: widths come from the model config before it (configs/model/*.yaml); only the toggles are set here.
model:
  init_args:
    image_branch:
      class_path: bevlab.models.StaticObjectImageBranch
    aggregator:
      class_path: bevlab.models.MaskedMax
    bev_decoder: null
    post_mean: false
    supervise_warped_image: true
    loss_weights:
      image_occlusion: 2.0
