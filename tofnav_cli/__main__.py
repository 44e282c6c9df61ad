from tofnav_cli.cli.app import main

main()
