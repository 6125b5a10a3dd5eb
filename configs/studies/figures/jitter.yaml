# Energy and outage against the jitter std eps0 (the profile's `jitters` grid): the robust policy against one
# trained ignoring the jitter.
description: "energy and outage against the jitter, robust vs untreated"
order: 3  # the paper's Section IV order
plot: lines
x: jitter
methods: [redq, untreated]
xlabel: jitter std eps0 (m)
panels:
  - {name: energy_vs_jitter, title: energy vs jitter}
  - {name: outage_vs_jitter, title: outage vs jitter, y: outage_rate, ylabel: outage probability (fraction of slots)}
