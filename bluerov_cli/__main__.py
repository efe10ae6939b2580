from bluerov_cli.cli import main

main()
