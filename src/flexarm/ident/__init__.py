"""ESPRIT eigenvalue identification (the paper's Appendix A): batch and streaming."""
