from gazeassist.cli import main

main()
