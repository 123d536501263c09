# Eq. (11) weights (paper Sec. 4.2 defaults); alpha_g: 0 switches L_g off
alpha_n: 2.0
alpha_g: 0.4
alpha_w: 0.001
reduction: mean    # Eq. (11) over the S steps: mean (default; alpha_w keeps its strength as data grow) or sum (the paper's literal sum)
