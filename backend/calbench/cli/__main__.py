from calbench.cli import main

main()
