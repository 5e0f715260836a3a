"""The paper reproduction, one script per reproduced quantity (see ``pipelines/reproduce_paper.py``)."""
