from markercl.cli import main

main()
