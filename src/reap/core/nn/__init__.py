"""Network parts that more than one chapter uses: the EMA vector quantiser (``vq``) and the action heads (``heads``)."""
