"""The paper's experiments (Tables I-IV, Figs. 3-4), each writing JSON + markdown + PNG figures."""
