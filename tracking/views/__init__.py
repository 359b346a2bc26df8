"""What a researcher looks at: rerun recordings with a stored blueprint (``views/rerun``) and the seeds' figures
reproduced with matplotlib (``views/figures``)."""
