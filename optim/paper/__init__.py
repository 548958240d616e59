"""The paper's protocol: one optimization (session), the protocol per subject (compare), its
tables and figures (report), the Rerun views of a run, and Table I pooled over folders."""
