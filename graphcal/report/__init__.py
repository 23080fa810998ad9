"""Reports: the HTML/Markdown document and its plots, robot and program pictures."""
