"""qorl.model: the learned world model (:class:`~qorl.model.tabular.TabularModel`)."""
