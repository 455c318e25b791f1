"""CBF-QP runtime safety filter (paper eq. cbf_qp). Imports nothing from the learned model,
the simulator or the studio: it runs alone on a real robot."""
