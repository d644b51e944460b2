# The paper's static+object ablation (Tab. 4: PON's 14 classes) at CPU size on the synthetic world's `benchmark`
# preset (see cpu/data.yaml and cpu/train.yaml), light backbone, 2 seeds.
#   bevlab ablate --grid configs/ablations/objects_cpu.yaml --out runs/objects_cpu --parallel 2
title: "Static+object ablation (paper Tab. 4), CPU size on the synthetic benchmark world"
setup:
  - [synth, --out, synthetic-benchmark-cpu, --preset, benchmark, --scenes, 48, --image-size, 225, 400, --workers, 2, --no-progress]
  - [prepare, nuscenes, --dataroot, synthetic-benchmark-cpu, --version, v1.0-synth, --out, synthetic-benchmark-cpu-labels/v1.0-synth, --workers, 2, --no-progress]
base: [../base.yaml, ../model/light.yaml, cpu/data.yaml, cpu/train.yaml, setting/static_object.yaml]
seeds: [0, 1]
rows:
  - {name: BEV, overlays: [components/bev.yaml]}
  - {name: BEV+Temp, overlays: [components/bev_temp.yaml]}
  - {name: BEV+Img, overlays: [components/img_bev.yaml]}
  - {name: BEV+Img+Post, overlays: [components/post_mean.yaml]}
  - {name: BEV+Img+Temp, overlays: [components/img_bev_temp.yaml]}
table: {columns: [BEV, Image, Temp, Post]}
