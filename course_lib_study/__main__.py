from course_lib_study.cli import main

raise SystemExit(main())
