"""The unified model's side: the labelled dataset on disk (``dataset``) and windowed access to it
for training (``data``)."""
