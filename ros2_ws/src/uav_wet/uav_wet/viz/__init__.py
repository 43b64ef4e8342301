"""Pictures of episodes and runs: PNG plots (the paper's Figs. 2-5), animated GIFs, and the
colours every display shares (the plots, RViz markers, the live view)."""
