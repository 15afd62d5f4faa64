//! Contralateral mirroring (CDA): reflect x with `M = diag(−1, 1, 1)` (`R → M R M`, `a → M a`,
//! `p → M p`) and swap left and right joints, nodes and sensors.
