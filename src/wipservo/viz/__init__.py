"""wipservo.viz"""
