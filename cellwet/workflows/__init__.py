"""What ties the layers together: ``cellwet simulate`` (a run and its files), ``analyze``
(tables, statistics and the report), the model predictions of a synthetic experiment and the demo."""
