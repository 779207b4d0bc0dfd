# Ablation: the default model without the skeleton (eq. 9) and blend (eq. 10) losses.
# Bone re-projection at inference stays on, as in every model; --set predictor.reproject_bones=false
# shows the raw network. motion-synth train config/train/attention_wgan_gp_no_skel_blend.yaml
data: ../data/pybullet.yaml
model:
  kind: gan
loss:
  skeleton: 0.0
  blend: 0.0
