"""The paper's experiments, reproduced in-process (and later over MAVLink).

    runner       paired seeds, the transport registry, parallel episodes with a progress bar
    inprocess    the in-process transport: (spec, strategy, seed) -> episode record
    progress     a small progress bar on stderr
    traces       assessment records -> per-step confidence and per-event points
    stats        t-tests, ANOVA, Tukey HSD and the hypothesis verdicts
    calibration  reliability table and expected calibration error
    figures      the PNG figures (paper Figs. 1-3 and a reliability diagram)
    report       report.md
    files        results.json and the per-episode CSV
    performance  Experiment 1 (static vs dynamic, four strategies)
    difficulty   Experiment 2 (easy->hard->easy vs hard->easy->hard)
    frontier     deliveries against process CPU per episode over the triggers' thresholds and the period
                 (frontier_report: report.md and verdicts; frontier_figure: the figure)
    cli          `etgoa experiment performance|difficulty`
"""
