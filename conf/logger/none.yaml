# No experiment logger (metrics.json and the console summary are still written).
{}
