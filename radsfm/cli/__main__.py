from radsfm.cli import main

main()
