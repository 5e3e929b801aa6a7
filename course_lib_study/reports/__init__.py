"""The study's pages, built from saved run folders only (nothing is rerun).

- `results`: the thesis's chapter-3 figures and tables from run folders;
- `results_page`: docs/results.md (`build_page`, `page_text`, `collect`);
- `study_page`: the study's section of that page, from `closed_loop`, `target`, `levers`
  and `probes`;
- `runs`: reading a run folder's settings of any form, forks and JSON-lines files;
- `cli`: ``python -m course_lib_study page [--check]``.
"""
