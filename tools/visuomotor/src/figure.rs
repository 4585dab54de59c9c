//! Figures like the paper's Fig. 3 and 4 (filled in below).
