# The paper's methods: a learner trained on a scheme (docs/model.md#schemes). The paper's comparisons are
# schemes, not code. Figures name these; a new method is a new entry.
redq: {algo: redq, scheme: robust, label: REDQ (proposed)}
ppo: {algo: ppo, scheme: robust, label: PPO}
a2c: {algo: a2c, scheme: robust, label: A2C}
random_move: {algo: redq, scheme: random_move, label: random move}
no_compression: {algo: redq, scheme: no_compression, label: without compression}
untreated: {algo: redq, scheme: untreated, label: untreated jitter}
conventional: {algo: redq, scheme: conventional, label: conventional (no jitter)}
reference: {algo: reference, scheme: robust, label: optimisation reference}
# The optimiser under each comparison scheme, the floor of that scheme's learner at every point (a scheme's method
# needs its reference here: ``reference_of``).
reference_random_move: {algo: reference, scheme: random_move, label: "optimisation reference, random move"}
reference_no_compression: {algo: reference, scheme: no_compression, label: "optimisation reference, without compression"}
reference_untreated: {algo: reference, scheme: untreated, label: "optimisation reference, untreated jitter"}
reference_conventional: {algo: reference, scheme: conventional, label: "optimisation reference, conventional"}
hybrid: {algo: hybrid, scheme: robust, label: "hybrid (learned flight, solved slots)"}
