from acrobot_hil.cli.app import main

main()
