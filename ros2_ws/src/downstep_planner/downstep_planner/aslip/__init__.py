"""The paper's actuated SLIP (Sec. II-C, III): its model, the fit to the human, the walker."""
