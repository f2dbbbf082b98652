"""The built-in MuJoCo PickApple simulator for the G1 with Dex3-1 hands."""
