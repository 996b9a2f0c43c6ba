from radsfm.cli.entry import main

main()
