# Noise corner: the realistic stage with a noisier position sensor, 4 nm RMS: a
# capacitive sensor at a wider bandwidth or range, or a strain-gauge sensor, whose
# noise is several times the 1 nm of the realistic preset.
description: realistic, 4 nm RMS sensor noise
base: realistic
sensor:
  noise_rms_nm: 4.0     # 4x the realistic preset's 1 nm RMS
