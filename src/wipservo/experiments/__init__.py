"""wipservo.experiments"""
