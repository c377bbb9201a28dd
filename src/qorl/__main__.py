from qorl.cli import main

raise SystemExit(main())
